// The history view (being built).
import { h } from '../dom.js';
export const title = () => 'history';
export function mount(root) {
  root.append(h('h1', {}, 'history'), h('p', {}, 'Not built yet.'));
  return {};
}
